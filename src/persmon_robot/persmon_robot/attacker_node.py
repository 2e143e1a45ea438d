"""attacker: a chapter 5 intruder that watches one robot, estimates its chain and strikes or reneges.

It observes ``robot``'s visits for ``T`` simulated seconds (from ``start``), estimates the chain
(``model:=mle`` maximum likelihood, ``bayes`` a Dirichlet posterior, ``oracle`` the MLE payoffs with
the defender's variance at the true chain, read from the plan), applies rule (5.3) with risk
aversion ``Lambda`` and either reneges (reported on ``/persmon/detections``) or announces
attack-when(j, i) on ``/persmon/status`` when the robot next leaves i; the monitor then decides
capture or success from the visits of every robot and reports the payoffs.

With a team (``game.team``) the game is played on the watched robot's region: the vertices of its
chain in the Markov plan on ``/persmon/plan`` (or the ``region`` parameter, comma-separated vertex
ids); without either, the whole graph.  Stays are merged, so the chain seen is the jump chain.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from std_msgs.msg import String

from persmon_msgs_json import Detection, Plan, Status, Visit, Visits, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.game.attacker import MODELS, decide
from persmon_planner.game.team import jump_chain, region_counts, region_spec
from persmon_planner.instance import instance_from_dict
from persmon_planner.nodes.common import each_visit, now_s, publish_json, spin_node, subscribe_json, use_sim_time
from persmon_planner.nodes.params import DescribedNode


class AttackerNode(DescribedNode):
    """Parameters: ``attacker_id``, ``robot`` (watched), ``start`` and ``T`` (sim s of observation),
    ``Lambda`` (risk aversion), ``L`` (attack duration), ``psi`` (capture penalty), ``rho``
    (defender's capture reward), ``model`` (mle|oracle|bayes), ``samples`` (bayes posterior draws),
    ``region`` (comma-separated vertex ids; default: the watched robot's region in the plan), ``seed``,
    ``decision_lag`` (sim s waited after the observation window so that its last visits have arrived)."""

    PARAM_DOCS = "attacker"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_attacker"), **kwargs)
        use_sim_time(self)
        p = self.declare_parameter
        self.attacker_id = int(p("attacker_id", 0).value)
        self.robot = int(p("robot", 0).value)
        self.start = float(p("start", 0.0).value)
        self.T = float(p("T", 100.0).value)
        self.Lambda = float(p("Lambda", 0.0).value)
        self.L = int(p("L", 8).value)
        self.psi = float(p("psi", 5.0).value)
        self.rho = float(p("rho", 5.0).value)
        self.model = str(p("model", "mle").value)
        self.lag = float(p("decision_lag", 2.0).value)
        self.samples = int(p("samples", 200).value)
        self.region_param = [x.strip() for x in str(p("region", "").value).split(",") if x.strip()]
        self.rng = np.random.default_rng(int(p("seed", 0).value))
        if self.model not in MODELS:
            raise ValueError(f"model: expected one of {', '.join(MODELS)}, got {self.model!r}")
        if self.samples < 2:
            raise ValueError(f"samples: must be >= 2, got {self.samples}")
        self.det_pub = self.create_publisher(String, topics.DETECTIONS, 10)
        self.status_pub = self.create_publisher(String, topics.STATUS, stream_qos())
        self.inst = None
        self.spec = None  # the game on the region (whole graph until a plan names the robot's region)
        self.region: list[int] = []  # vertex positions of the game, in its order
        self.plan_chain: tuple[list[int], np.ndarray] | None = None  # the watched robot's (positions, matrix)
        self.seen: list[tuple[int, float]] = []
        self.decision = None
        self.t_decide: float | None = None
        self.attack_started = False
        subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos())
        subscribe_json(self, (Visit, Visits), topics.VISITS, each_visit(self, self.on_visit), stream_qos())
        subscribe_json(self, Plan, topics.PLAN, self.on_plan, latched_qos())
        self.timer = self.create_timer(0.02, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_instance(self, msg: InstanceMsg) -> None:
        inst = instance_from_dict(msg.document)
        inst.require_connected()  # InstanceError (logged and dropped) before any state changes
        if self.region_param:
            region = [inst.idx(v) for v in self.region_param]  # InstanceError -> logged, dropped
        else:
            region = list(range(inst.n))
        self.spec = region_spec(inst, region, L=self.L, psi=self.psi, rho=self.rho)
        self.inst, self.region = inst, region

    def on_plan(self, plan: Plan) -> None:
        """The watched robot's chain in a Markov plan: its region (unless ``region`` is set) and, for
        ``oracle``, its true jump chain."""
        if plan.kind != "markov" or self.inst is None:
            return
        r = plan.robot(self.robot)
        if r is None:
            return
        pos = [self.inst.idx(v) for v in r.vertices]
        self.plan_chain = (pos, np.asarray(r.matrix, dtype=float))
        if not self.region_param and self.decision is None:
            self.region = pos
            self.spec = region_spec(self.inst, self.region, L=self.L, psi=self.psi, rho=self.rho)

    def true_chain(self) -> np.ndarray | None:
        """The watched robot's jump chain over ``self.region`` (oracle), or None without a plan."""
        if self.plan_chain is None:
            return None
        pos, P = self.plan_chain
        k = [pos.index(v) for v in self.region]  # ValueError if the region is not in the robot's chain
        return jump_chain(P[np.ix_(k, k)])

    def on_visit(self, v: Visit) -> None:
        if v.robot != self.robot or self.inst is None:
            return
        self.seen.append((self.inst.idx(v.vertex), v.arrive))
        if self.decision is not None and not self.decision.renege and not self.attack_started:
            i = self.decision.when_i
            if self.seen[-1][0] == i and v.arrive >= self.t_decide:
                self.launch(v.arrive)

    def on_tick(self) -> None:
        now = now_s(self)
        if self.decision is None and self.inst is not None and now >= self.start + self.T + self.lag:
            try:
                self.decide_now(now)
            except ValueError as exc:  # e.g. oracle without the watched robot's chain: retried next tick
                self.get_logger().error(f"attacker {self.attacker_id}: cannot decide yet: {exc}",
                                        throttle_duration_sec=5.0)

    def decide_now(self, now: float) -> None:
        """Rule (5.3) on the transitions seen in [start, start + T], in the game on the region."""
        spec = region_spec(self.inst, self.region, L=self.L, psi=self.psi, rho=self.rho)
        P_true = None
        if self.model == "oracle":
            P_true = self.true_chain()
            if P_true is None:
                raise ValueError("model 'oracle' needs the watched robot's chain on /persmon/plan")
        counts = region_counts(self.seen, self.region, spec.adjacency, t_start=self.start,
                               t_end=self.start + self.T)
        self.spec, self.counts = spec, counts
        d = decide(spec, counts, self.T, self.Lambda, model=self.model, rng=self.rng, samples=self.samples,
                   P_true=P_true)
        # back to instance positions
        self.decision = d = type(d)(renege=d.renege, vertex_j=self.region[d.vertex_j], when_i=self.region[d.when_i],
                                    expected_payoff=d.expected_payoff, variance=d.variance, score=d.score)
        self.t_decide = self.start + self.T
        info = {"attacker": self.attacker_id, "robot": self.robot, "T": self.T, "Lambda": self.Lambda,
                "model": self.model, "transitions": int(counts.sum()), "score": d.score,
                "expected_payoff": d.expected_payoff, "variance": d.variance,
                "region": [self.inst.ids[v] for v in self.region]}
        if d.renege:
            self.get_logger().info(f"attacker {self.attacker_id}: reneges (best score {d.score:.4g})")
            publish_json(self, self.det_pub, Detection(kind="attack", time=now, data={**info, "outcome": "renege",
                                                                              "attacker_payoff": 0.0,
                                                                              "defender_payoff": 0.0}))
            return
        j, i = self.inst.ids[d.vertex_j], self.inst.ids[d.when_i]
        self.get_logger().info(f"attacker {self.attacker_id}: attack-when({j}, {i}), expected {d.expected_payoff:.4g}")
        for v, t in self.seen:  # the robot may already have left i since the decision time
            if v == d.when_i and t >= self.t_decide:
                self.launch(t)
                break

    def launch(self, t_start: float) -> None:
        self.attack_started = True
        d = self.decision
        data = {"attacker": self.attacker_id, "robot": self.robot, "vertex": self.inst.ids[d.vertex_j],
                "when": self.inst.ids[d.when_i], "start": t_start, "L": self.L, "phi": float(self.inst.phi[d.vertex_j]),
                "psi": self.psi, "rho": self.rho, "expected_payoff": d.expected_payoff, "model": self.model,
                "T": self.T, "Lambda": self.Lambda}
        publish_json(self, self.status_pub, Status(event="attack", time=t_start, data=data))


def main(args: list[str] | None = None) -> int:
    return spin_node(AttackerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
