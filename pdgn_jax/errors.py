"""Errors a user can cause; the CLI prints them as one line (`pdgn: error: …`) and exits 2."""


class UserError(Exception):
    """Bad input: a missing run directory, a corrupt checkpoint, an incompatible run, …"""


class TrainingFailed(UserError):
    """A run stopped on non-finite losses or rewards; its last good checkpoint is kept."""


class Aborted(KeyboardInterrupt):
    """A second SIGINT/SIGTERM: stop at once without saving; summary.json says "aborted".

    exit_code follows the shell's 128 + signal number: 130 for SIGINT, 143 for SIGTERM."""

    def __init__(self, exit_code: int = 130):
        super().__init__(exit_code)
        self.exit_code = exit_code
