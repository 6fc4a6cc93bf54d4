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

  - name: stuck on fallback fires when the brain never decides; stop-only ticks do not count
    interval: 15s
    input_series:
      - series: 'cerebra_cerebellum_decisions_total{instance="stuck", source="fallback"}'
        values: '0+140x50'
      - series: 'cerebra_cerebellum_decisions_total{instance="stuck", source="hard_avoid"}'
        values: '0+10x50'
      - series: 'cerebra_cerebellum_decisions_total{instance="fine", source="brain"}'
        values: '0+120x50'
      - series: 'cerebra_cerebellum_decisions_total{instance="fine", source="fallback"}'
        values: '0+30x50'
      - series: 'cerebra_cerebellum_decisions_total{instance="idle", source="stop"}'
        values: '0+150x50'
    alert_rule_test:
      - eval_time: 4m
        alertname: CerebraStuckOnFallback
        exp_alerts: []
      - eval_time: 11m
        alertname: CerebraStuckOnFallback
        exp_alerts:
          - exp_labels: {severity: warning, instance: stuck}
            exp_annotations:
              summary: "Decisions stuck on fallback"
              description: "93.33% of driving decisions are the local fallback, not the brain."

  - name: a collision fires at once, no collision stays quiet
    interval: 15s
    input_series:
      - series: 'cerebra_sim_collisions_total{instance="sim:9101", object="wall_north"}'
        values: '0 0 0 1 1 1'
      - series: 'cerebra_sim_collisions_total{instance="sim:9101", object="box_1"}'
        values: '0 0 0 0 0 0'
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
