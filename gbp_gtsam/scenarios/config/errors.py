"""The application's input error: :class:`ScenarioError`."""


class ScenarioError(ValueError):
    """A bad parameter or scenario; the message names file, key, value and expectation."""
