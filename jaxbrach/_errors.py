"""Error types raised by jaxbrach."""


class ConfigError(ValueError):
    """A configuration or model file is malformed.

    The message always names the file, the field and what was expected, e.g.
    ``configs/models/x.toml: links[2].mass: expected a positive number, got -1.0``.
    """

    def __init__(self, source: str, field: str, expected: str, got: object = None):
        self.source, self.field, self.expected, self.got = source, field, expected, got
        msg = f"{source}: {field}: expected {_one_line(expected)}"
        if got is not None:
            msg += f", got {_short(repr(got))}"
        super().__init__(msg)


_MAX_GOT = 120  # characters of a bad value quoted in a message


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _short(text: str) -> str:
    """``text`` on one line, cut to about ``_MAX_GOT`` characters (a 400-digit number or a
    whole table is quoted by its start and its length)."""
    text = _one_line(text)
    if len(text) <= _MAX_GOT:
        return text
    return f"{text[:_MAX_GOT - 40]}... ({len(text)} characters)"


class SimulationError(RuntimeError):
    """A rollout produced a non-finite state (it blew up)."""
