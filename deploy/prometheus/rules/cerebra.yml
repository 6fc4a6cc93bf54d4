# Alert rules for the cerebra stack. Unit tests: deploy/prometheus/tests/cerebra_test.yml
# (run by tests/stack/test_deploy_prometheus.py through `promtool test rules`).
groups:
  - name: cerebra
    rules:
      - alert: CerebraTargetDown
        expr: up{job=~"sim|brain|cerebellum|gateway"} == 0
        for: 1m
        labels: {severity: critical}
        annotations:
          summary: "{{ $labels.job }} ({{ $labels.instance }}) is down"
          description: "Prometheus has not scraped {{ $labels.job }} for over a minute."

      - alert: CerebraControlLoopOverrunning
        # Share of control ticks whose period exceeded 1.5x the nominal period (10 Hz -> 150 ms).
        expr: |
          sum by (instance) (rate(cerebra_cerebellum_tick_overruns_total[1m]))
            / sum by (instance) (rate(cerebra_cerebellum_tick_period_seconds_count[1m])) > 0.05
        for: 1m
        labels: {severity: warning}
        annotations:
          summary: "Control loop overrunning on {{ $labels.instance }}"
          description: "{{ $value | humanizePercentage }} of control ticks overran their period."

      - alert: CerebraBrainFailing
        # Seen from the cerebellum: timeouts, refused connections and error answers alike.
        expr: |
          sum by (instance) (rate(cerebra_cerebellum_brain_failures_total[2m]))
            / sum by (instance) (rate(cerebra_cerebellum_brain_requests_total[2m])) > 0.5
        for: 1m
        labels: {severity: critical}
        annotations:
          summary: "Brain requests failing"
          description: "{{ $value | humanizePercentage }} of brain requests failed over 2 minutes; the robot runs on fallback."

      - alert: CerebraBrainErrors
        # Seen from the brain itself, per backend: 5xx answers (model failed, unparsable output, overloaded, timeout).
        expr: |
          sum by (backend) (rate(cerebra_brain_requests_total{status=~"5.."}[5m]))
            / sum by (backend) (rate(cerebra_brain_requests_total[5m])) > 0.2
        for: 2m
        labels: {severity: warning}
        annotations:
          summary: "Brain backend {{ $labels.backend }} answers errors"
          description: "{{ $value | humanizePercentage }} of /act requests end in a 5xx."

      - alert: CerebraBrainSlow
        # p95 above one brain period (5 s at the default 0.2 Hz): actions arrive stale.
        expr: |
          histogram_quantile(0.95, sum by (le, backend) (rate(cerebra_brain_request_latency_seconds_bucket[5m]))) > 5
        for: 5m
        labels: {severity: warning}
        annotations:
          summary: "Brain backend {{ $labels.backend }} is slow"
          description: "p95 /act latency is {{ $value | humanizeDuration }}."

      - alert: CerebraStuckOnFallback
        # While an instruction is active (decisions other than stop), almost nothing comes from the brain.
        expr: |
          sum by (instance) (rate(cerebra_cerebellum_decisions_total{source="fallback"}[5m]))
            / sum by (instance) (rate(cerebra_cerebellum_decisions_total{source!="stop"}[5m])) > 0.8
        for: 5m
        labels: {severity: warning}
        annotations:
          summary: "Decisions stuck on fallback"
          description: "{{ $value | humanizePercentage }} of driving decisions are the local fallback, not the brain."

      - alert: CerebraSimCollision
        expr: increase(cerebra_sim_collisions_total[5m]) > 0
        labels: {severity: warning}
        annotations:
          summary: "The robot collided with {{ $labels.object }} in the sim"
          description: "{{ $value | humanize }} collisions with {{ $labels.object }} in the last 5 minutes."
