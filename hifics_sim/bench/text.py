"""Text from plug-ins (grounder names, exception messages, tracebacks) made safe to show: on a terminal,
in a log, in table.md and, escaped, in the report's HTML."""

from __future__ import annotations

import html
import re
import traceback

# C0 and C1 control characters but newline and tab: ESC starts terminal sequences ("\x1b[2J" clears the
# screen), CR overwrites a line, and none of them belongs in HTML or markdown.
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")
# results.jsonl and the console get a message on one line, cut here; errors.log has it whole.
MESSAGE_LIMIT = 300


def printable(text: str) -> str:
    """``text`` as valid UTF-8 with every control character but ``\\n`` and ``\\t`` shown as its escape
    (``\\x1b``), a lone surrogate (a path decoded with ``surrogateescape``) as its escape too: no message
    from a plug-in can drive the terminal, or make writing a log or report fail."""
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    return _CONTROL.sub(lambda match: f"\\x{ord(match.group()):02x}", text)


def html_text(text: str) -> str:
    """``text`` (``printable``) escaped for an HTML element's content."""
    return html.escape(printable(text), quote=False)


def html_attr(text: str) -> str:
    """``text`` (``printable``) escaped for a quoted HTML attribute's value."""
    return html.escape(printable(text), quote=True)


def one_line(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """``text`` (``printable``) with its whitespace runs (newlines included) made single spaces, cut to
    ``limit`` characters."""
    flat = " ".join(printable(text).split())
    return flat if len(flat) <= limit else flat[: limit - 1] + "…"


def describe(error: BaseException) -> str:
    """'ClassName: message' for any exception, even one whose ``__str__`` raises."""
    try:
        message = str(error)
    except Exception as failure:
        message = f"<str() of the exception raised {type(failure).__name__}>"
    return printable(f"{type(error).__name__}: {message}")


def format_traceback() -> str:
    return printable(traceback.format_exc())
