"""The project's error for unusable input, in a module of its own: the command line (and every
process that imports it, such as the log writers spawned from it) needs it without pydantic."""


class ConfigError(ValueError):
    """A config file that cannot be used; raised before anything moves."""
