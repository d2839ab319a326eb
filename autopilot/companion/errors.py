"""Why a flight cannot go on."""


class FlightError(RuntimeError):
    """A vehicle missing, unhealthy, refusing or misconfigured; one line naming it and what to do."""
