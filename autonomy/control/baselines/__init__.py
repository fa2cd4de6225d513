"""Controllers a user would pick instead of RAS-MPC, for the benchmark and selectable in config.

- :class:`LosPid`: line-of-sight guidance with PID heading and PI speed loops
  (what ArduSub, MOOS-IvP and DUNE fly);
- ``Nmpc`` (``autonomy.control.baselines.nmpc``): the same model, stage cost
  and limits solved online by CasADi/IPOPT, with the lookup tables' horizon
  and value function as terminal cost (``nmpc``) or a 16 s horizon and the
  quadratic cost-to-go of the linearised problem (``nmpc_long``); needs the
  ``bench`` extra.
"""

from autonomy.control.baselines.los_pid import LosPid
from autonomy.control.config import LosPidConfig

__all__ = ["LosPid", "LosPidConfig"]
