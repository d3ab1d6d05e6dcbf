import os
import sys

# The repository root holds the extension's own __init__.py; tests import core, addon and
# their helpers (tests.support) as top-level packages from here.
ROOT = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, ROOT)


def pytest_runtest_logstart(nodeid, location):
    # a crash in native code kills pytest before it reports the test: make test prints this
    path = os.environ.get("RADIOSITY_LAST_TEST")
    if path:
        with open(path, "w") as f:
            f.write(nodeid + "\n")


def pytest_sessionfinish(session, exitstatus):
    session.config._radiosity_exit = int(exitstatus)


def pytest_unconfigure(config):
    # The bpy 4.2 module can crash while Python tears it down (after every test has run and
    # been reported): leave with pytest's own exit status instead.
    bpy = sys.modules.get("bpy")
    if bpy is not None and bpy.app.version < (5, 0, 0):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(getattr(config, "_radiosity_exit", 0))
