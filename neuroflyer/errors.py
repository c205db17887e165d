"""The base of every error raised for input or a run the project cannot use."""


class NeuroflyerError(Exception):
    """Its message names the problem; the ``neuroflyer`` command prints it without a traceback and exits with 2."""
