"""Errors a user can cause; the CLI prints them as one line (`pdgn: error: …`) and exits 2."""


class UserError(Exception):
    """Bad input: a missing run directory, a corrupt checkpoint, an incompatible run, …"""


class TrainingFailed(UserError):
    """A run stopped on non-finite losses or rewards; its last good checkpoint is kept."""
