"""``python -m sb3_pwcq``: the same as the ``sb3-pwcq`` command."""

from sb3_pwcq.cli import main

main()
