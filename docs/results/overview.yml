# The studies of docs/results.md, one row per study and method (python -m sb3_cfp.experiments overview).
title: Online fine-tuning against the same updates spent offline
studies:
  - label: Cube Double (5k offline)
    report: cube
    control: cube_control/compare_with_study.json
  - label: Cube Double (15k / 17k offline)
    report: cube_long
    control: cube_long_control/compare_with_long.json
  - label: Cube Triple (5k offline)
    report: cube_triple
    control: cube_triple_control/compare_with_study.json
  - label: Cube Double, QCFQL (5k offline)
    report: cube_qcfql
    control: cube_qcfql_control/compare_with_study.json
  - label: Lift (10k offline)
    report: lift
    control: lift_control/compare_with_study.json
  - label: Lift (30k / 32k offline)
    report: lift_long
  - label: Cube Double, 25 demos, from the plateau (150k offline)
    report: plateau_cube_25demos
    control: plateau_cube_25demos_control/compare_with_study.json
