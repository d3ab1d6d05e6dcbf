import os
import sys

# The repository root holds the extension's own __init__.py; tests import core and addon
# as top-level packages from here, and their helpers from tests/.
ROOT = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(ROOT, "tests"))
sys.path.insert(0, ROOT)
