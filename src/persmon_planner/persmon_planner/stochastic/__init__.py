"""Multi-robot stochastic patrolling (thesis chapter 4): Markov-chain policies and their expected reward.

Modules: :mod:`.model` (per-instance precomputation, :class:`MarkovPolicy`), :mod:`.objective`
(F_t, H_t, q(e), f, f2, f3, per-vertex detection), :mod:`.direct_search` (Algorithm 5),
:mod:`.multi` (4.6.2 ascent), :mod:`.tours` (Algorithm 4), :mod:`.local_moves` (4.7),
:mod:`.simulate` (the problem statement simulated: trajectories, events, detections, Monte Carlo)
and :mod:`.api` (``plan_markov``, ``evaluate_markov``).

Corrections to the thesis, each shown by a test against a simulation of its own problem statement:

1. Lemmas 4.3.2/4.3.3 (and 4.8.1's adversarial S): an event at j while the robot is on an edge
   into j is detected when the robot reaches j at the end of that edge; the printed formula uses
   the first *return* time there (ring of Remark 4.5.3: 1/2 - 1/n instead of 1/2).
2. Eq. 4.1 for m >= 2: the event's duration is shared by all robots, so their misses are not
   independent; f integrates the product of per-robot detection curves over the duration.
3. Eqs. 4.15-4.18 (f2, f3) for m >= 2: the adversary needs one instant at which the whole team
   is in a bad joint state, and the event's duration is again shared: its escape chance is
   ``max over joint states of E_L[prod_r P(T_r > L)]``, not ``prod_r max_e E_L[P(T_r > L)]`` (the
   printed product over-estimated f2 by 10-30 % and f3 by up to 25 % with uniform or pmf
   durations; exact for one robot or fixed durations).  The adversary watches every robot; with
   periodic chains whose periods are not coprime only one phase class of joint states recurs, and
   f2/f3 are then the worst phasing (``objective.adversarial_team_miss(starts=...)`` gives a given one).
4. 4.7.2 vertex addition: the printed renormalisation does not give stochastic rows.
"""

from .model import MarkovPolicy, StochasticModel

__all__ = ["MarkovPolicy", "StochasticModel"]
