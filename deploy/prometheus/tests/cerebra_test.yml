# promtool test rules deploy/prometheus/tests/cerebra_test.yml  -- a firing and a quiet case for every alert.
rule_files:
  - ../rules/cerebra.yml
evaluation_interval: 15s

tests:
  - name: target down fires after a minute, only for the dead target
    interval: 15s
    input_series:
      - series: 'up{job="brain", instance="brain:8000"}'
        values: '1 1 0 0 0 0 0 0'
      - series: 'up{job="sim", instance="sim:9101"}'
        values: '1 1 1 1 1 1 1 1'
    alert_rule_test:
      - eval_time: 45s
        alertname: CerebraTargetDown
        exp_alerts: []
      - eval_time: 1m45s
        alertname: CerebraTargetDown
        exp_alerts:
          - exp_labels: {severity: critical, job: brain, instance: "brain:8000"}
            exp_annotations:
              summary: "brain (brain:8000) is down"
              description: "Prometheus has not scraped brain for over a minute."

  - name: control loop overrunning (10% of ticks) fires, 1% does not
    interval: 15s
    input_series:
      # 10 Hz -> 150 ticks per 15 s
      - series: 'cerebra_cerebellum_tick_period_seconds_count{instance="bad"}'
        values: '0+150x20'
      - series: 'cerebra_cerebellum_tick_overruns_total{instance="bad"}'
        values: '0+15x20'
      - series: 'cerebra_cerebellum_tick_period_seconds_count{instance="good"}'
        values: '0+150x20'
      - series: 'cerebra_cerebellum_tick_overruns_total{instance="good"}'
        values: '0+1.5x20'
    alert_rule_test:
      - eval_time: 3m
        alertname: CerebraControlLoopOverrunning
        exp_alerts:
          - exp_labels: {severity: warning, instance: bad}
            exp_annotations:
              summary: "Control loop overrunning on bad"
              description: "10% of control ticks overran their period."

  - name: brain failing (all requests fail) fires, healthy brain does not
    interval: 15s
    input_series:
      - series: 'cerebra_cerebellum_brain_requests_total{instance="c1"}'
        values: '0+3x20'
      - series: 'cerebra_cerebellum_brain_failures_total{instance="c1", reason="connect"}'
        values: '0+3x20'
      - series: 'cerebra_cerebellum_brain_requests_total{instance="c2"}'
        values: '0+3x20'
      - series: 'cerebra_cerebellum_brain_failures_total{instance="c2", reason="timeout"}'
        values: '0+0x20'
    alert_rule_test:
      - eval_time: 30s
        alertname: CerebraBrainFailing
        exp_alerts: []
      - eval_time: 4m
        alertname: CerebraBrainFailing
        exp_alerts:
          - exp_labels: {severity: critical, instance: c1}
            exp_annotations:
              summary: "Brain requests failing"
              description: "100% of brain requests failed over 2 minutes; the robot runs on fallback."

  - name: brain backend errors fire for the failing backend only (4xx are the caller's fault)
    interval: 15s
    input_series:
      - series: 'cerebra_brain_requests_total{backend="cloud", status="502"}'
        values: '0+2x30'
      - series: 'cerebra_brain_requests_total{backend="cloud", status="200"}'
        values: '0+2x30'
      - series: 'cerebra_brain_requests_total{backend="rule", status="200"}'
        values: '0+4x30'
      - series: 'cerebra_brain_requests_total{backend="rule", status="400"}'
        values: '0+4x30'
    alert_rule_test:
      - eval_time: 6m
        alertname: CerebraBrainErrors
        exp_alerts:
          - exp_labels: {severity: warning, backend: cloud}
            exp_annotations:
              summary: "Brain backend cloud answers errors"
              description: "50% of /act requests end in a 5xx."

  - name: brain slow (every request 5-10 s) fires, fast backend does not
    interval: 15s
    input_series:
      - series: 'cerebra_brain_request_latency_seconds_bucket{backend="ollama", le="5"}'
        values: '0x40'
      - series: 'cerebra_brain_request_latency_seconds_bucket{backend="ollama", le="10"}'
        values: '0+1x40'
      - series: 'cerebra_brain_request_latency_seconds_bucket{backend="ollama", le="+Inf"}'
        values: '0+1x40'
      - series: 'cerebra_brain_request_latency_seconds_bucket{backend="rule", le="0.01"}'
        values: '0+3x40'
      - series: 'cerebra_brain_request_latency_seconds_bucket{backend="rule", le="5"}'
        values: '0+3x40'
      - series: 'cerebra_brain_request_latency_seconds_bucket{backend="rule", le="10"}'
        values: '0+3x40'
      - series: 'cerebra_brain_request_latency_seconds_bucket{backend="rule", le="+Inf"}'
        values: '0+3x40'
    alert_rule_test:
      - eval_time: 3m
        alertname: CerebraBrainSlow
        exp_alerts: []
      - eval_time: 9m
        alertname: CerebraBrainSlow
        exp_alerts:
          - exp_labels: {severity: warning, backend: ollama}
            exp_annotations:
              summary: "Brain backend ollama is slow"
              description: "p95 /act latency is 9.75s."

  # The series below start the way the services export them: every known label set at 0 from start-up
  # (the cerebellum's five decision sources, the sim's arena objects), then increments.
  - name: stuck on fallback fires during a 150 s brain outage while the robot dithers at a wall
    interval: 15s
    input_series:
      # 10 Hz ticks = 150 per 15 s. Brain healthy until 5m, dead 5m-7m30s (fallback, hard_avoid and
      # safety_slowdown take turns, no brain decision), back from 7m45s.
      - series: 'cerebra_cerebellum_decisions_total{instance="robot", source="brain"}'
        values: '0+140x20 2800x9 2940+140x19'
      - series: 'cerebra_cerebellum_decisions_total{instance="robot", source="fallback"}'
        values: '0x20 60+60x9 600x20'
      - series: 'cerebra_cerebellum_decisions_total{instance="robot", source="hard_avoid"}'
        values: '0+10x20 250+50x9 710+10x19'
      - series: 'cerebra_cerebellum_decisions_total{instance="robot", source="safety_slowdown"}'
        values: '0x20 40+40x9 400x20'
      - series: 'cerebra_cerebellum_decisions_total{instance="robot", source="stop"}'
        values: '0x40'
    alert_rule_test:
      - eval_time: 4m45s
        alertname: CerebraStuckOnFallback
        exp_alerts: []
      - eval_time: 5m45s
        alertname: CerebraStuckOnFallback
        exp_alerts: []
      - eval_time: 7m15s
        alertname: CerebraStuckOnFallback
        exp_alerts:
          - exp_labels: {severity: warning, instance: robot}
            exp_annotations:
              summary: "Decisions stuck on fallback"
              description: "100% of the brain-or-fallback decisions are the local fallback, not the brain."
      - eval_time: 9m30s
        alertname: CerebraStuckOnFallback
        exp_alerts: []

  - name: stuck on fallback stays quiet for a healthy brain at a wall and for an idle robot
    interval: 15s
    input_series:
      # Healthy brain, robot working along a wall: the safety layers take most ticks, the fallback none.
      - series: 'cerebra_cerebellum_decisions_total{instance="wall", source="brain"}'
        values: '0+50x40'
      - series: 'cerebra_cerebellum_decisions_total{instance="wall", source="hard_avoid"}'
        values: '0+60x40'
      - series: 'cerebra_cerebellum_decisions_total{instance="wall", source="safety_slowdown"}'
        values: '0+40x40'
      - series: 'cerebra_cerebellum_decisions_total{instance="wall", source="fallback"}'
        values: '0+0x40'
      # A brief brain hiccup: a few fallback ticks among brain ones.
      - series: 'cerebra_cerebellum_decisions_total{instance="hiccup", source="brain"}'
        values: '0+120x40'
      - series: 'cerebra_cerebellum_decisions_total{instance="hiccup", source="fallback"}'
        values: '0+30x40'
      # No instruction: only stop ticks.
      - series: 'cerebra_cerebellum_decisions_total{instance="idle", source="stop"}'
        values: '0+150x40'
      - series: 'cerebra_cerebellum_decisions_total{instance="idle", source="brain"}'
        values: '0x40'
      - series: 'cerebra_cerebellum_decisions_total{instance="idle", source="fallback"}'
        values: '0x40'
    alert_rule_test:
      - eval_time: 9m
        alertname: CerebraStuckOnFallback
        exp_alerts: []

  - name: the first collision with each object fires at once; no collision stays quiet
    interval: 15s
    input_series:
      # Every object of the arena is exported at 0 when the episode starts.
      - series: 'cerebra_sim_collisions_total{instance="sim:9101", object="wall_north"}'
        values: '0 0 0 1 1 1'
      - series: 'cerebra_sim_collisions_total{instance="sim:9101", object="box_1"}'
        values: '0 0 0 0 0 0'
      # An object of a new episode hit before its 0 was ever scraped: its first sample is already 1.
      - series: 'cerebra_sim_collisions_total{instance="sim:9101", object="obstacle_3"}'
        values: '_ _ _ 1 1 1'
    alert_rule_test:
      - eval_time: 30s
        alertname: CerebraSimCollision
        exp_alerts: []
      - eval_time: 1m
        alertname: CerebraSimCollision
        exp_alerts:
          - exp_labels: {severity: warning, instance: "sim:9101", object: wall_north}
            exp_annotations:
              summary: "The robot collided with wall_north in the sim"
              description: "1 collisions with wall_north in the last 5 minutes."
          - exp_labels: {severity: warning, instance: "sim:9101", object: obstacle_3}
            exp_annotations:
              summary: "The robot collided with obstacle_3 in the sim"
              description: "1 collisions with obstacle_3 in the last 5 minutes."

  - name: an old collision stops alerting after 5 minutes
    interval: 1m
    input_series:
      - series: 'cerebra_sim_collisions_total{instance="sim:9101", object="wall_east"}'
        values: '0 1x15'
    alert_rule_test:
      - eval_time: 3m
        alertname: CerebraSimCollision
        exp_alerts:
          - exp_labels: {severity: warning, instance: "sim:9101", object: wall_east}
            exp_annotations:
              summary: "The robot collided with wall_east in the sim"
              description: "1 collisions with wall_east in the last 5 minutes."
      - eval_time: 12m
        alertname: CerebraSimCollision
        exp_alerts: []

  - name: a task running for over 10 minutes fires, one that ends in time does not
    interval: 1m
    input_series:
      - series: 'cerebra_cerebellum_task_elapsed_seconds{instance="slow"}'
        values: '0+60x15'
      - series: 'cerebra_cerebellum_task_elapsed_seconds{instance="quick"}'
        values: '0+60x5 0x10'
    alert_rule_test:
      - eval_time: 10m
        alertname: CerebraTaskRunningTooLong
        exp_alerts: []
      - eval_time: 13m
        alertname: CerebraTaskRunningTooLong
        exp_alerts:
          - exp_labels: {severity: warning, instance: slow}
            exp_annotations:
              summary: "A task has been running too long on slow"
              description: "The current task has run for 13m 0s without ending."
