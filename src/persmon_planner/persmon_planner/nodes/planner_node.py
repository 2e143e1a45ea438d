"""planner: loads an instance, plans, and publishes ``/persmon/instance`` and ``/persmon/plan``.

Both topics are RELIABLE, TRANSIENT_LOCAL, depth 1, so a node started later still gets them.
An invalid instance is logged and nothing is published; the node keeps running.
"""

from __future__ import annotations

from typing import Any

from std_msgs.msg import String

from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json import MessageError, Plan, Status, topics
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.nodes.params import DescribedNode

from ..instance import InstanceError, instance_to_dict, load_instance
from ..message_checks import check_robot, check_time, horizon
from ..scenario import default_instance_path
from .common import guard, now_s, plan_robots, publish_json, spin_node, subscribe_json, use_sim_time


class PlannerNode(DescribedNode):
    """Parameters: ``instance`` (path; '' = the shipped default), ``kind`` (walks|markov),
    ``algorithm`` (markov: also ``regions``, connected regions with random walks, the start
    of the distributed algorithm), ``robots`` (0 = fewest meeting the constraints, walks only), ``objective``
    and ``seed`` (markov), ``graph_latency`` (r(v) for .graph maps); walks for noisy travel: ``risk`` (> 0:
    the first plan keeps every vertex's violation probability under it, latency.robustness, and re-plans
    after a loss keep the model, see :meth:`replan_robust`) with ``speed_cv``, ``stop_rate``,
    ``stop_mean``, ``risk_runs``; ``plan_file``: publish this plan (JSON
    of ``persmon plan``: walks, Markov chains or reactive) as the first plan instead of planning; ``state_file``
    ('' = none): every plan published is saved there (atomically), and a planner that starts and finds a plan of
    its instance there publishes that plan in force again (same id and start) instead of a new plan from t = 0
    (a restart, docs/reliability.md).
    Reactive plans (``kind`` ``reactive``, inferred from an ``algorithm`` that names one of the field's strategies,
    persmon_planner.strategies): ``robots`` robots (0: 1) at start vertices spread by ``spread_starts`` (``seed``),
    ``params`` (a JSON object: the strategy's parameters); a loss re-plans nothing (the robots go on with the
    team the monitor reports)."""

    PARAM_DOCS = "planner"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("persmon_planner", **kwargs)
        use_sim_time(self)
        self.instance_path = str(self.declare_parameter("instance", "").value) or str(default_instance_path())
        self.kind = str(self.declare_parameter("kind", "walks").value)
        self.algorithm = str(self.declare_parameter("algorithm", "").value)
        self.robots = int(self.declare_parameter("robots", 0).value)
        self.objective = str(self.declare_parameter("objective", "random").value)
        self.seed = int(self.declare_parameter("seed", 0).value)
        self.graph_latency = float(self.declare_parameter("graph_latency", 0.0).value)
        self.replan_algorithm = str(self.declare_parameter("replan_algorithm", "latency-walks").value)
        # walks for noisy travel (latency.robustness): risk > 0 plans the first plan for that violation probability
        self.risk = float(self.declare_parameter("risk", 0.0).value)
        self.speed_cv = float(self.declare_parameter("speed_cv", 0.0).value)
        self.stop_rate = float(self.declare_parameter("stop_rate", 0.0).value)
        self.stop_mean = float(self.declare_parameter("stop_mean", 0.0).value)
        self.risk_runs = int(self.declare_parameter("risk_runs", 1000).value)
        self.plan_file = str(self.declare_parameter("plan_file", "").value)  # publish this walk plan first
        self.params_json = str(self.declare_parameter("params", "{}").value)  # reactive: the strategy's parameters
        self.kind = self.reactive_kind(self.kind, self.algorithm)
        self.state_file = str(self.declare_parameter("state_file", "").value)
        self.inst_pub = self.create_publisher(String, topics.INSTANCE, latched_qos())
        self.plan_pub = self.create_publisher(String, topics.PLAN, latched_qos())
        self.status_sub = subscribe_json(self, Status, topics.STATUS, self.on_status, stream_qos())
        self.inst = None
        self.plan: Plan | None = None
        self.plan_id = 0
        self.agreed: dict[int, tuple[int, Any]] = {}  # robot -> (version, MarkovPolicy) its heartbeats report
        self.load_and_plan()

    @staticmethod
    def reactive_kind(kind: str, algorithm: str) -> str:
        """``reactive`` for a strategy's name (with ``kind`` walks, the default, or reactive); ValueError naming
        the field on a mismatch."""
        from ..strategies import REACTIVE_ALGORITHMS

        if algorithm in REACTIVE_ALGORITHMS:
            if kind not in ("walks", "reactive"):
                raise ValueError(f"algorithm: {algorithm!r} is a reactive strategy, not a {kind!r} planner "
                                 f"(kind: 'reactive' or leave it unset)")
            return "reactive"
        if kind == "reactive":
            raise ValueError(f"algorithm: kind 'reactive' needs one of {', '.join(REACTIVE_ALGORITHMS)}, "
                             f"got {algorithm!r}")
        if kind not in ("walks", "markov"):
            raise ValueError(f"kind: expected 'walks', 'markov' or 'reactive', got {kind!r}")
        return kind

    def reactive_plan(self, robot_ids: list[int] | None, start_time: float) -> Plan:
        """Start vertices spread over the graph (strategies.spread_starts, ``seed``) unless ``params`` gives
        ``start`` (one vertex position per robot, in id order)."""
        from ..plans import reactive_to_plan, strategy_params_json
        from ..strategies import spread_starts

        params = strategy_params_json(self.params_json, "params")
        ids = robot_ids if robot_ids is not None else list(range(1))
        given = params.get("start")
        if given is not None:
            if (not isinstance(given, list) or len(given) != len(ids)
                    or not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < self.inst.n for v in given)):
                raise ValueError(f"params.start: expected {len(ids)} vertex positions 0..{self.inst.n - 1}")
            starts = list(given)
        else:
            starts = spread_starts(self.inst, len(ids), self.seed)
        return reactive_to_plan(self.inst, self.algorithm, dict(zip(ids, starts)), params=params,
                                info={"algorithm": self.algorithm, "seed": self.seed}, plan_id=self.plan_id,
                                start_time=start_time)

    # ------------------------------------------------------------------ planning
    def load_and_plan(self) -> None:
        try:
            opts = {"latency": self.graph_latency or None} if self.instance_path.endswith(".graph") else {}
            self.inst = load_instance(self.instance_path, **opts)
            self.inst.require_connected()
        except (InstanceError, ValueError, OSError) as exc:
            self.get_logger().error(f"invalid instance {self.instance_path!r}: {exc}; publishing nothing")
            self.inst = None
            return
        publish_json(self, self.inst_pub, InstanceMsg(document=instance_to_dict(self.inst)))
        resumed = self.resume_state()
        if resumed is not None:
            self.plan_id = resumed.plan_id
            self.publish_plan(resumed)
            return
        if self.plan_file:
            from ..plans import plan_to_chains, plan_to_reactive, plan_to_walks

            try:
                with open(self.plan_file) as fh:
                    plan = Plan.from_json(fh.read())
                check = {"markov": plan_to_chains, "reactive": plan_to_reactive}.get(plan.kind, plan_to_walks)
                check(self.inst, plan)  # every id checked
                self.kind = plan.kind  # re-plans after a loss make plans of the same kind
            except (OSError, MessageError, InstanceError, ValueError) as exc:
                self.get_logger().error(f"plan_file {self.plan_file!r}: {exc}; publishing nothing")
                return
            plan.plan_id, plan.start_time = self.plan_id, 0.0
            self.publish_plan(plan)
            return
        self.publish_plan(self.make_plan(list(range(self.robots)) if self.robots else None))

    def make_plan(self, robot_ids: list[int] | None, start_time: float = 0.0) -> Plan | None:
        """Plan for ``robot_ids`` (None: as many robots as the planner needs)."""
        from ..plans import markov_to_plan, walks_to_plan

        assert self.inst is not None
        n_robots = None if robot_ids is None else len(robot_ids)
        try:
            if self.kind == "reactive":
                return self.reactive_plan(robot_ids, start_time)
            if self.kind == "markov":
                from ..stochastic.api import evaluate_markov, plan_markov

                if self.algorithm == "regions":  # a plain start for the distributed local moves
                    from ..replan import region_policies

                    pols = region_policies(self.inst, n_robots or 1)
                else:
                    pols = plan_markov(self.inst, n_robots or 1, objective=self.objective,
                                       algorithm=self.algorithm or "direct-search", seed=self.seed)
                ev = evaluate_markov(self.inst, pols)
                info = {"algorithm": self.algorithm or "direct-search", "objective": self.objective,
                        "expected_reward": ev["expected_reward"], "f2": ev["f2"], "f3": ev["f3"],
                        "total_reward": ev["total_reward"]}
                plan = markov_to_plan(self.inst, pols, info=info, plan_id=self.plan_id, start_time=start_time,
                                      robot_ids=robot_ids)
            elif self.risk > 0 and self.plan is None:  # the first plan; re-plans use replan_algorithm
                from ..latency.robustness import NoiseModel, plan_latency_robust

                rp = plan_latency_robust(self.inst, self.algorithm or "tsp-spacing",
                                         NoiseModel(self.speed_cv, self.stop_rate, self.stop_mean), self.risk,
                                         robots=n_robots, seed=self.seed, runs=self.risk_runs)
                info = {"algorithm": self.algorithm or "tsp-spacing", "risk": self.risk, "inflation": rp.inflation,
                        "robots_nominal": rp.robots_nominal,
                        "max_violation_probability": rp.robustness["max_violation_probability"]}
                plan = walks_to_plan(self.inst, rp.walks, info=info, plan_id=self.plan_id, start_time=start_time,
                                     robot_ids=robot_ids)
            else:
                from ..latency.planners import plan_latency

                res = plan_latency(self.inst, self.algorithm or "tsp-spacing", robots=n_robots, seed=self.seed,
                                   check=robot_ids is None)
                info = {"algorithm": res.algorithm, "runtime_s": res.runtime_s,
                        "max_latency": res.info.get("max_latency")}
                plan = walks_to_plan(self.inst, res.walks, info=info, plan_id=self.plan_id, start_time=start_time,
                                     robot_ids=robot_ids)
        except (InstanceError, ValueError) as exc:
            self.get_logger().error(f"planning failed: {exc}")
            return None
        return plan

    def resume_state(self) -> Plan | None:
        """The plan in force saved in ``state_file`` by a previous run of this planner, if it fits the instance."""
        import json
        from pathlib import Path

        from ..plans import plan_to_chains, plan_to_walks

        if not self.state_file or not Path(self.state_file).is_file():
            return None
        try:
            doc = json.loads(Path(self.state_file).read_text())
            if doc.get("instance") != self.inst.name:
                raise ValueError(f"instance: {str(doc.get('instance'))[:40]!r}, this planner's is {self.inst.name!r}")
            plan = Plan.from_doc(doc.get("plan"))
            (plan_to_walks if plan.kind == "walks" else plan_to_chains)(self.inst, plan)  # ids checked
        except (OSError, ValueError, MessageError, InstanceError, AttributeError) as exc:
            self.get_logger().warning(f"state_file {self.state_file!r}: {exc}; planning afresh")
            return None
        self.get_logger().info(f"resuming plan {plan.plan_id} (start {plan.start_time:g}) from {self.state_file}")
        return plan

    def save_state(self, plan: Plan) -> None:
        if not self.state_file:
            return
        from ..visit_log import write_json_atomic

        try:
            write_json_atomic(self.state_file, {"instance": self.inst.name, "plan": plan.to_dict()})
        except OSError as exc:
            self.get_logger().error(f"state_file {self.state_file!r}: {exc}")

    def publish_plan(self, plan: Plan | None) -> None:
        if plan is None:
            return
        self.plan = plan
        self.agreed = {}
        self.save_state(plan)
        publish_json(self, self.plan_pub, plan)
        self.get_logger().info(f"published plan {plan.plan_id} ({plan.kind}, {len(plan.robots)} robots, "
                               f"start {plan.start_time:g})")
        self.plan_id += 1

    # ------------------------------------------------------------------ re-planning
    def on_status(self, st: Status) -> None:
        """``replan`` requests (from the monitor on a robot loss/return): plan for ``robots``.
        Heartbeats (``alive``) of the current plan that carry the robot's agreed chain (distributed
        local moves) are kept, so a re-plan starts from the chains the robots actually agreed on."""
        if st.event == "alive":
            if isinstance(st.data.get("robot"), int) and self.plan is not None:
                check_robot(st.data["robot"], plan_robots(self), "data.robot")
            self.note_agreed(st.data)
            return
        if st.event != "replan" or self.inst is None:
            return
        ids = st.data.get("robots")
        limit = guard(self).limits.max_robots
        if (not isinstance(ids, list) or not ids or len(ids) > limit or len(set(ids)) != len(ids)
                or not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < 2**31 for i in ids)):
            raise MessageError(f"data.robots: expected a non-empty list of at most {limit} distinct robot ids, "
                               f"got {str(ids)[:80]}")
        start = st.data.get("start_time", now_s(self))
        if isinstance(start, bool) or not isinstance(start, (int, float)) or not 0 <= start < 1e15:
            raise MessageError(f"data.start_time: expected a simulated time >= 0, got {str(start)[:40]}")
        limit = horizon(now_s(self), self.plan.start_time if self.plan is not None else 0.0)
        start = check_time(float(start), "data.start_time", limit)
        check_time(st.time, "time", limit)
        if self.plan is not None and sorted(r.robot for r in self.plan.robots) == sorted(ids):
            return  # nothing changed (e.g. a duplicate request)
        if self.kind == "reactive":
            self.get_logger().info(f"reactive plan: robots {sorted(ids)} go on without a new plan "
                                   f"({st.data.get('reason', '')})")
            return
        self.get_logger().info(f"re-planning for robots {sorted(ids)} from t={start:g} ({st.data.get('reason', '')})")
        plan = self.replan_for(sorted(ids), start)
        # planning took simulated time (a Monte Carlo under a fast clock): keep the lead the request gave
        late = now_s(self) + max(0.0, start - st.time) - start
        if plan is not None and late > 0:
            self.get_logger().warning(f"re-planning took {late:g} sim s past the lead asked for: the plan "
                                      f"starts at t={start + late:g}, not {start:g}")
            plan.start_time = start + late
        self.publish_plan(plan)

    def replan_for(self, ids: list[int], start: float) -> Plan | None:
        """Walks: Algorithm 3 (``replan_algorithm``) with the remaining robots.  Markov: the lost
        robots' vertices are re-assigned by 4.7.2 additions when only robots were lost, and a
        fresh plan is made when a robot came back."""
        from ..plans import markov_to_plan, plan_to_chains, walks_to_plan

        if self.kind != "markov" and self.risk > 0:
            return self.replan_robust(ids, start)
        if self.kind != "markov":
            from ..latency.planners import plan_latency

            # check=False: the walks are still evaluated exactly (res.latency), but fewer robots may not be
            # able to meet every r(v), and Algorithm 3's min-max weighted walks are then the best plan
            # to have, not an error; the violations it leaves are logged and put in the plan's info
            try:
                res = plan_latency(self.inst, self.replan_algorithm, robots=len(ids), seed=self.seed, check=False)
            except (InstanceError, ValueError) as exc:
                self.get_logger().error(f"re-planning failed: {exc}")
                return None
            over = [str(self.inst.ids[v]) for v in range(self.inst.n) if res.latency[v] > self.inst.r[v] + 1e-9]
            if over:
                self.get_logger().warning(f"re-plan for robots {ids}: latency above r(v) at {len(over)} vertices "
                                          f"({', '.join(over[:5])}{'...' if len(over) > 5 else ''})")
            return walks_to_plan(self.inst, res.walks, plan_id=self.plan_id, start_time=start, robot_ids=ids,
                                 info={"algorithm": res.algorithm, "max_latency": res.info.get("max_latency"),
                                       "replan_for": ids, "violations": over})
        from ..replan import reassign_markov
        from ..stochastic.api import MarkovPolicy

        old = plan_to_chains(self.inst, self.plan) if self.plan is not None else {}
        if not set(ids) <= set(old):
            return self.make_plan(ids, start_time=start)
        team = {r: MarkovPolicy(v, P) for r, (v, P) in old.items()}
        agreed = {r: pol for r, (_v, pol) in self.agreed.items() if r in team}
        mixed = {**team, **agreed}
        if agreed and sorted(v for p in mixed.values() for v in p.vertices) == list(range(self.inst.n)):
            team = mixed  # the robots' agreed chains (heartbeats), where they form a partition of V
            self.get_logger().info(f"re-planning from the agreed chains of robots {sorted(agreed)}")
        try:
            kept = reassign_markov(self.inst, team, ids, objective=self.objective)
        except ValueError as exc:
            self.get_logger().warning(f"{exc}; planning afresh")
            return self.make_plan(ids, start_time=start)
        return markov_to_plan(self.inst, [kept[r] for r in ids], plan_id=self.plan_id, start_time=start,
                              robot_ids=ids, info={"algorithm": "reassign-4.7.2", "replan_for": ids})


    def replan_robust(self, ids: list[int], start: float) -> Plan | None:
        """Walks with ``risk`` > 0: the re-plan keeps the noise model (latency.robustness.replan_latency_robust:
        ``algorithm``, then ``replan_algorithm``, on inflated lengths, ``risk_runs`` / 5 Monte Carlo runs per
        plan tried);
        when the smaller team cannot meet ``risk``, the plan with the smallest violation probability."""
        from ..latency.robustness import NoiseModel, replan_latency_robust
        from ..plans import walks_to_plan

        try:
            rp = replan_latency_robust(self.inst, (self.algorithm or "tsp-spacing", self.replan_algorithm),
                                       NoiseModel(self.speed_cv, self.stop_rate, self.stop_mean), self.risk,
                                       robots=len(ids), seed=self.seed, runs=max(50, self.risk_runs // 5))
        except (InstanceError, ValueError) as exc:
            self.get_logger().error(f"re-planning failed: {exc}")
            return None
        mv = rp.robustness["max_violation_probability"]
        if mv is None or mv > self.risk:
            self.get_logger().warning(f"re-plan for robots {ids}: violation probability {mv} above risk "
                                      f"{self.risk:g} (the best of {len(rp.tried)} inflations)")
        return walks_to_plan(self.inst, rp.walks, plan_id=self.plan_id, start_time=start, robot_ids=ids,
                             info={"algorithm": rp.tried[-1]["algorithm"] if mv is not None and mv <= self.risk
                                   else "best of " + ", ".join(dict.fromkeys(t["algorithm"] for t in rp.tried)),
                                   "replan_for": ids, "risk": self.risk,
                                   "inflation": rp.inflation, "max_violation_probability": mv,
                                   "risk_met": mv is not None and mv <= self.risk})

    def note_agreed(self, data: dict[str, Any]) -> None:
        """Keep the newest agent entry ``{v, vertices, matrix}`` a robot's heartbeat reports for the current
        plan.  A malformed entry raises ValueError, which subscribe_json logs (the message is dropped)."""
        from ..stochastic.model import policy_from_entry

        r, e = data.get("robot"), data.get("agent")
        if self.plan is None or not isinstance(r, int) or not isinstance(e, dict):
            return
        if data.get("plan_id") != self.plan.plan_id:
            return
        v, pol = policy_from_entry(e, self.inst.n)
        if r not in self.agreed or v > self.agreed[r][0]:
            self.agreed[r] = (v, pol)


def main(args: list[str] | None = None) -> int:
    return spin_node(PlannerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
