"""The benchmark's profiles (how many queries, which sweep points) and the paper's reference time."""

from __future__ import annotations

#: The paper's time for tree generation and search at R = 20 (Sec. V; 1.7 GHz PC, 256 MB RAM).
PAPER_SECONDS = 0.3

#: ``quick`` is ``make bench`` (about half a minute with the demonstrator's recordings cached);
#: ``full`` is ``--full``. Keys: ``queries`` held-out queries (seed 1000); ``baseline_queries``
#: of them for the baselines; ``dls_seeds`` random DLS seeds; ``alpha`` / ``T`` / ``R`` sweep
#: points on ``sweep_queries``; ``examples`` database sizes; ``db_sizes`` / ``db_queries`` the
#: database-size timing; ``finger_*`` the URDF variants; ``tree_*`` the tree-size counts;
#: ``node_requests`` service calls; ``loo_examples`` leave-one-out queries (None: every example);
#: ``multi_queries`` / ``multi_seed`` the candidates of the multi-assignment benchmark;
#: ``multi_variant_*`` the same count on a URDF variant (0 queries: not run); ``timing_rounds`` further
#: passes of every tree mode over the held-out queries, the modes' order rotated per pass, whose times
#: with the first pass's give each answer's time as the median of its solves (a transient slowdown of the
#: machine during one mode's pass would otherwise be that mode's time).
PROFILES: dict[str, dict] = {
    'quick': {
        'queries': 30, 'baseline_queries': 30, 'dls_seeds': 8,
        'alpha': [0.0, 0.25, 0.5, 0.75, 1.0], 'T': [1, 2, 5, 10, 20], 'R': [5, 10, 20, 50, 100, 200],
        'sweep_queries': 20, 'examples': [10, 20, 50, 100, 200], 'db_sizes': [50, 1000, 10_000, 100_000],
        'db_queries': 10, 'finger_queries': 8, 'finger_examples': 50, 'finger_source': 'synthetic',
        'tree_R': [5, 10, 20, 50], 'tree_queries': 10, 'node_requests': 20,
        'loo_examples': None, 'multi_queries': 200, 'multi_seed': 5000,
        'multi_variant_fingers': 4, 'multi_variant_source': 'synthetic', 'multi_variant_queries': 100,
        'timing_rounds': 3,
    },
    'full': {
        'queries': 200, 'baseline_queries': 100, 'dls_seeds': 16,
        'alpha': [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0], 'T': [1, 2, 3, 5, 10, 15, 20],
        'R': [5, 10, 20, 50, 100, 200], 'sweep_queries': 100, 'examples': [10, 20, 50, 100, 200, 500, 1000],
        'db_sizes': [50, 200, 1000, 10_000, 100_000], 'db_queries': 50, 'finger_queries': 20,
        'finger_examples': 30, 'finger_source': 'auto',
        'tree_R': [5, 10, 20, 50, 100, 200], 'tree_queries': 30, 'node_requests': 200,
        'loo_examples': None, 'multi_queries': 500, 'multi_seed': 5000,
        'multi_variant_fingers': 4, 'multi_variant_source': 'auto', 'multi_variant_queries': 20,
        'timing_rounds': 3,
    },
}
