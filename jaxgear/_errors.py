"""Exceptions raised for user errors and failed simulations."""


class JaxgearError(Exception):
    """Base class: an error the user can act on (the CLI prints it as one line)."""


class ParameterError(JaxgearError, ValueError):
    """A parameter is missing, malformed or outside its valid range."""


class SimulationError(JaxgearError, RuntimeError):
    """The solver failed or produced non-finite values."""
