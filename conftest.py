import os
import sys

# The repository root holds the extension's own __init__.py; tests import core and addon
# as top-level packages from here.
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
