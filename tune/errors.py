"""The one error type of bad input, for every layer of ``tune``.

A setting, an option or a file that cannot be used raises :class:`InputError`, whose message
names the bad value and what is allowed, on one line. It is a ValueError, so that a caller of the
Python API catches it as one; the command line prints it as ``error: MESSAGE`` and exits with
status 2 (:func:`tune.commands.main`).
"""


class InputError(ValueError):
    """Bad input; the message names the bad value and what is allowed, on one line."""


class SettingError(InputError):
    """A bad value of one search setting (a field of :class:`tune.search.settings.SearchConfig`).

    ``str()`` names the setting by its field name (``popsize must be >= 2 for cmaes, got 1``); a
    command line that took it from an option names the option instead (:meth:`named`).

    Attributes:
        setting: the field's name.
        problem: what is wrong with its value, without the name.
    """

    def __init__(self, setting: str, problem: str) -> None:
        super().__init__(f"{setting} {problem}")
        self.setting = setting
        self.problem = problem

    def named(self, name: str) -> str:
        """The message with the setting called ``name`` (``--popsize``, say)."""
        return f"{name} {self.problem}"
