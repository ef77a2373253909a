"""``python -m tpdmp.cli``: the ``tpdmp`` command."""

from ._main import main

main()
