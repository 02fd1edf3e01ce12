"""The terminal's keys as a command source, for a rig driven from a shell (``deploy``).

:class:`TerminalKeys` puts the terminal in cbreak mode (keys arrive one by one, unechoed),
reads them on a background thread and hands each to a :class:`robopfnn.command.sources.
KeyboardSource` as the viewer's key code (the arrow keys' escape sequences included), so the
keys do in a shell what they do in the viewer. :func:`key_codes` is the translation, alone so
that it can be tested without a terminal. Ctrl-C still interrupts.
"""

from __future__ import annotations

import os
import sys
import threading
from typing import IO, Any

from robopfnn.command.command import Command
from robopfnn.command.sources import (
    KEY_DOWN,
    KEY_LEFT,
    KEY_RIGHT,
    KEY_SPACE,
    KEY_UP,
    CommandSource,
    KeyboardSource,
)
from robopfnn.errors import ConfigError

_ARROWS = {"A": KEY_UP, "B": KEY_DOWN, "C": KEY_RIGHT, "D": KEY_LEFT}


def key_codes(text: str) -> list[int]:
    """The viewer's key codes of the characters ``text`` a terminal sent: ``ESC [ A``..``D``
    are the arrows, letters are upper-cased, space is space; other bytes are dropped."""
    out: list[int] = []
    i = 0
    while i < len(text):
        ch = text[i]
        if ch == "\x1b" and text[i + 1 : i + 2] in ("[", "O") and text[i + 2 : i + 3] in _ARROWS:
            out.append(_ARROWS[text[i + 2]])
            i += 3
            continue
        if ch == " ":
            out.append(KEY_SPACE)
        elif ch.isascii() and ch.isalnum():
            out.append(ord(ch.upper()))
        i += 1
    return out


class TerminalKeys(CommandSource):
    """Keys typed in the terminal steer ``keyboard`` (close it to give the terminal back).

    Args:
        keyboard: The source the keys step.
        stream: The terminal (default: standard input).

    Raises:
        ConfigError: the stream is not a terminal.
    """

    def __init__(self, keyboard: KeyboardSource, stream: IO[str] | None = None) -> None:
        self.keyboard = keyboard
        self.stream = stream or sys.stdin
        if not self.stream.isatty():
            raise ConfigError("--commands keyboard reads the terminal's keys: run it in a "
                              "terminal, or give a timeline file")  # fmt: skip
        import termios
        import tty

        self._fd = self.stream.fileno()
        self._saved: Any = termios.tcgetattr(self._fd)
        tty.setcbreak(self._fd)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._read, name="terminal-keys", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        import select

        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.1)
            if not ready:
                continue
            text = os.read(self._fd, 64).decode("ascii", errors="ignore")
            with self._lock:
                for code in key_codes(text):
                    self.keyboard.press(code)

    def poll(self, t_s: float) -> Command | None:
        with self._lock:
            return self.keyboard.poll(t_s)

    def close(self) -> None:
        """Stop reading and give the terminal its settings back."""
        import termios

        self._stop.set()
        self._thread.join(timeout=1.0)
        termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
