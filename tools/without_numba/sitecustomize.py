# hide numba: `import numba` raises ImportError, as on a machine without the compiler
import sys

sys.modules["numba"] = None
