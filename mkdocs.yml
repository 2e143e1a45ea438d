site_name: persmon
site_description: Multi-robot persistent monitoring on ROS 2 Jazzy
repo_url: ""
docs_dir: docs
site_dir: out/site
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.suggest]
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src/persmon_planner, src/persmon_robot, src/persmon_msgs_json]
          options:
            show_source: false
            docstring_style: sphinx
            show_root_heading: true
            heading_level: 3
            filters: ["!^_"]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - Latency constraints: concepts/latency.md
      - Markov-chain patrols: concepts/markov.md
      - Patrol chains or free chains: markov-chains.md
      - The patrolling game: concepts/game.md
      - Robust defender: concepts/robust-defender.md
      - Algorithms: concepts/algorithms.md
      - The field's strategies: strategies.md
      - Distributed local moves: concepts/distributed.md
      - Exact latency: exact-latency.md
  - Architecture: architecture.md
  - Nodes:
      - Nodes and topics: nodes/index.md
      - Topics and messages: nodes/topics.md
      - Reactive strategies on robots: reactive-strategies-on-robots.md
      - Fleets (many robots per process): fleets.md
      - planner: nodes/planner.md
      - robot: nodes/robot.md
      - monitor: nodes/monitor.md
      - clock: nodes/clock.md
      - world: nodes/world.md
      - estimator: nodes/estimator.md
      - viz: nodes/viz.md
      - recorder: nodes/recorder.md
      - base_sim: nodes/base_sim.md
      - attacker: nodes/attacker.md
  - Command line: cli.md
  - Experiments and sweeps: experiments.md
  - Instance files: instances.md
  - Running on real robots:
      - Installing (colcon, venv): install.md
      - Robot bases, Nav2, noisy travel: real-robots/bases.md
      - Sensors: real-robots/sensors.md
      - Authentication and hostile input: security.md
      - Message validity: message-validity.md
  - Reliability:
      - Restarts, respawn, chaos: reliability.md
      - Fast clocks, lost robots and hosts: liveness.md
      - Network partitions: netns-partitions.md
      - Network partitions (namespaces): netns-partitions.md
  - Recording and watching: recording.md
  - Benchmarks: benchmarks.md
  - Tests:
      - The suite: testing.md
      - Independent checks: independent-checks.md
  - Dependencies: dependencies.md
  - Corrections to the thesis: corrections.md
  - API reference:
      - api/index.md
      - api/instance.md
      - api/latency.md
      - api/routing.md
      - api/stochastic.md
      - api/game.md
      - api/strategies.md
      - api/messages.md
