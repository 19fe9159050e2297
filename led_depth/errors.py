"""User-facing errors: one line naming the culprit; the CLI prints it and exits 2."""
from ledsim.errors import LedsimError


class LedDepthError(LedsimError):
    """A mistake the user can fix: a missing root, a mismatched dataset, a bad option."""
