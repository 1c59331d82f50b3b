"""One module per sub-command of the ``contacthandover`` CLI (see `contacthandover.cli`)."""
