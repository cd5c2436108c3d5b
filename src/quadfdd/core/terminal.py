"""Text that cannot drive a terminal: one escaping function for every printer, and the streams that use it.

A file name, a model's notes or a string read from a log may hold control characters: ESC starts the
terminal's escape sequences (colours, cursor moves, OSC 52 writes the clipboard), BEL rings, CR returns
to the start of the line and a newline starts a line that may read ``Error: ...`` while the command
succeeds. `printable` writes each as a visible escape (``\\x1b``, ``\\n``, ``\\u202e``) and the bytes of a
file name that are not UTF-8 (Python holds them as lone surrogates) as ``\\xNN``; every other character
is unchanged, so ordinary text (accents, ``−``, ``×``, ``²``) prints as it is. The escapes are valid JSON
string escapes too, so escaping a JSON document keeps it JSON.

The command line runs each command with its standard streams behind `EscapingStream`: everything written
there, by quadfdd, click, numpy or a warning, passes through `printable`. While a command's own code runs
(`strict`), a newline is kept only at the end of what one write gives, so one ``click.echo`` is one line
and a value inside it cannot start another.

A reader that closes the pipe early (``quadfdd log x.BIN | head -1``) ends the output, not the command: the
rest of what it prints goes to the null device and its files are still written, with no error (a broken
pipe on stdout is the reader's choice, not a failure).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys

#: control characters (C0, DEL, C1), the bidirectional overrides that reorder what a line shows, and the
#: lone surrogates of undecodable bytes
_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069\ud800-\udfff]")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(match: re.Match) -> str:
    c = match.group()
    if c in _NAMED:
        return _NAMED[c]
    code = ord(c)
    if 0xDC80 <= code <= 0xDCFF:  # an undecodable byte of a file name (surrogateescape)
        return f"\\x{code - 0xDC00:02x}"
    return f"\\u{code:04x}"


#: a lone surrogate: an undecodable byte of a file name (surrogateescape) or half of a pair split by damage
_SURROGATE = re.compile("[\ud800-\udfff]")


def unicode_text(text: str) -> str:
    """`text` with each lone surrogate written as `printable` writes it (``\\xNN`` for an undecodable byte), every
    other character unchanged: text that encodes as UTF-8, for what quadfdd writes that is not a terminal (a
    JSON document's strings: ``\\udcff`` there decodes to no character any UTF-8 reader takes)."""
    return text if _SURROGATE.search(text) is None else _SURROGATE.sub(_escape, text)


def printable(text, keep: str = "") -> str:
    """`text` with every control character but those in `keep` written as an escape (see the module
    docstring); text without any is returned unchanged."""
    text = str(text)
    if _UNSAFE.search(text) is None:
        return text
    if not keep:
        return _UNSAFE.sub(_escape, text)
    return _UNSAFE.sub(lambda m: m.group() if m.group() in keep else _escape(m), text)


class EscapingStream(io.TextIOBase):
    """A text stream that writes what it is given through `printable` to `raw` (see the module docstring).

    Parameters
    ----------
    raw : text stream
        Where the escaped text goes (the process's stdout or stderr).
    strict : bool
        Keep a newline only at the end of each write (one write, one line or several whole lines ending
        it); otherwise keep every newline (help pages, tracebacks, warnings).
    """

    def __init__(self, raw, strict: bool = False):
        super().__init__()
        self.raw, self.strict = raw, strict

    def write(self, text) -> int:
        if not isinstance(text, str):
            raise TypeError(f"write() argument must be str, not {type(text).__name__}")
        if self.strict:
            body = text.rstrip("\n")
            text_out = printable(body) + text[len(body):]
        else:
            text_out = printable(text, keep="\n\t")
        try:
            self.raw.write(text_out)
        except BrokenPipeError:
            self._reader_gone()
        return len(text)

    def _reader_gone(self) -> None:
        """The pipe's reader closed it: point the stream's descriptor at the null device (module docstring)."""
        try:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self.raw.fileno())
            os.close(null)
            self.raw.flush()  # what was buffered goes to the null device now
        except (OSError, ValueError, AttributeError):
            pass

    def writable(self) -> bool:
        return True

    def flush(self) -> None:
        try:
            self.raw.flush()
        except BrokenPipeError:
            self._reader_gone()

    def isatty(self) -> bool:
        return bool(getattr(self.raw, "isatty", lambda: False)())

    def fileno(self) -> int:
        return self.raw.fileno()

    @property
    def encoding(self):
        return getattr(self.raw, "encoding", "utf-8")

    @property
    def errors(self):
        return getattr(self.raw, "errors", "strict")


def unescaped(stream):
    """The stream behind an `EscapingStream` (for a progress bar, which draws with CR and ESC itself)."""
    while isinstance(stream, EscapingStream):
        stream = stream.raw
    return stream


@contextlib.contextmanager
def escaped_output(strict: bool = False):
    """Run the block with sys.stdout and sys.stderr behind `EscapingStream` (see the module docstring)."""
    saved = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = (EscapingStream(unescaped(s), strict) for s in saved)
    try:
        yield
    finally:
        for s in (sys.stdout, sys.stderr):
            try:
                s.flush()
            except (OSError, ValueError):
                pass
        sys.stdout, sys.stderr = saved
