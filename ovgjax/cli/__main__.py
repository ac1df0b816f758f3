"""``python -m ovgjax.cli``: the ``ovgjax`` command."""

from ovgjax.cli import main

main()
