"""``selfcal doctor``: checks of what the agent will need, each ok / warn / FAIL."""
