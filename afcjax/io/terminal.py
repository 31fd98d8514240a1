"""Lines for the terminal: user text printed safely, and an OSError as a phrase (the command-line tools' messages)."""
from __future__ import annotations

import errno
import sys


def say(*lines: str, stream=None) -> None:
    """Print ``lines`` (to ``stream``, default stdout), one a line, each with its control characters escaped
    (``\\x1b``, ``\\n``): a spec name, a label or a path given by the user cannot move the cursor, recolour the
    terminal or forge a line."""
    print("\n".join("".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in line)
                    for line in lines), file=stream or sys.stdout)


def os_error_text(exc: OSError) -> str:
    """An OSError as a phrase: its reason, errno name and file (``free some space`` for a full disk)."""
    name = errno.errorcode.get(exc.errno, "") if exc.errno is not None else ""
    text = (exc.strerror or str(exc) or type(exc).__name__) + (f" ({name})" if name else "")
    text += f" at {exc.filename!r}" if exc.filename else ""
    return text + (": free some space" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else "")
