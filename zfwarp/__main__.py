"""``python -m zfwarp <command>``: the same as the ``zfwarp`` command."""

from zfwarp.cli import main

main()
