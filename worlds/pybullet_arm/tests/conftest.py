import os
import sys

HERE = os.path.dirname(__file__)
sys.path.insert(0, HERE)
# the package of this checkout, not an installed copy of another one
sys.path.insert(0, os.path.dirname(HERE))
