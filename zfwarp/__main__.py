"""``python -m zfwarp <command>``: the same as the ``zfwarp`` command."""

from .cli import main

main()
