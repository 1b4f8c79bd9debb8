"""Error types raised by jaxbrach."""


class ConfigError(ValueError):
    """A configuration or model file is malformed.

    The message always names the file, the field and what was expected, e.g.
    ``configs/models/x.toml: links[2].mass: expected a positive number, got -1.0``.
    """

    def __init__(self, source: str, field: str, expected: str, got: object = None):
        self.source, self.field, self.expected = source, field, expected
        msg = f"{source}: {field}: expected {expected}"
        if got is not None:
            msg += f", got {got!r}"
        super().__init__(msg)


class SimulationError(RuntimeError):
    """A rollout produced a non-finite state (it blew up)."""
