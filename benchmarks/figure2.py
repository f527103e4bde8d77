"""Reproduce the paper's Figure 2 (the grid, tables, figures): the same as ``sb3-pwcq reproduce``.

The script's body lives in ``sb3_pwcq/reproduce.py`` so the installed command can run it; read it there,
top to bottom.

    python benchmarks/figure2.py [--backend local|ray] [--seeds 0 1 2 3 4] [--out results/figure2]
"""

from sb3_pwcq.reproduce import main

if __name__ == "__main__":
    main()
