"""The scripts of finished investigations; each is written up in docs/studies/<topic>.md."""
