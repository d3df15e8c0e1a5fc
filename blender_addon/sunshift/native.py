# SPDX-License-Identifier: GPL-3.0-or-later
"""Loads the native module lazily, turning a missing or mismatched build into a clear message."""
import sys


def load():
    """Returns sunshift._native or raises ImportError saying what to do."""
    try:
        from . import _native
    except ImportError as e:
        raise ImportError(
            "Sunshift's native module is missing or was built for another Python "
            f"(this Blender runs Python {sys.version_info.major}.{sys.version_info.minor}); "
            f"rebuild it with scripts/build.sh or reinstall the add-on zip. Details: {e}") from e
    return _native
