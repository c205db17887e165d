"""The base of every error raised for input or a run the project cannot use."""


class NeuroflyerError(Exception):
    """Its message names the problem; the ``neuroflyer`` command prints it without a traceback and exits with 2."""


class ConfigError(NeuroflyerError, ValueError):
    """A configuration that cannot run or cannot be read back: an environment setting that cannot be flown (a
    negative delay, noise or lag, a malformed vector, ...) or a training run that cannot start."""
