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
        # Of the ticks where the brain or the local fallback chose the command, almost all were the fallback.
        # hard_avoid and safety_slowdown override either of them (near a wall they take many ticks, brain or
        # not), and stop ticks mean no instruction: both are left out of the share. A short window and `for`,
        # so a brain outage of a couple of minutes is seen while it lasts (fires ~1.5 min into one).
        expr: |
          sum by (instance) (rate(cerebra_cerebellum_decisions_total{source="fallback"}[1m]))
            / sum by (instance) (rate(cerebra_cerebellum_decisions_total{source=~"brain|fallback"}[1m])) > 0.8
        for: 1m
        labels: {severity: warning}
        annotations:
          summary: "Decisions stuck on fallback"
          description: "{{ $value | humanizePercentage }} of the brain-or-fallback decisions are the local fallback, not the brain."

      - alert: CerebraSimCollision
        # The sim exports every arena object's counter at 0 when the episode starts, so increase() sees the first
        # collision; the second clause catches a series whose first scrape already counts one (a collision in
        # the seconds between a reset and the next scrape): it has a value now and none 5 minutes ago.
        expr: |
          increase(cerebra_sim_collisions_total[5m]) > 0
            or (cerebra_sim_collisions_total > 0 unless cerebra_sim_collisions_total offset 5m)
        labels: {severity: warning}
        annotations:
          summary: "The robot collided with {{ $labels.object }} in the sim"
          description: "{{ $value | humanize }} collisions with {{ $labels.object }} in the last 5 minutes."

      - alert: CerebraTaskRunningTooLong
        # A task (an instruction) still running after 10 minutes of the loop's clock: the brain never said
        # done and its time limit (--task-time-limit-s, 300 s by default) is longer than that, or off.
        expr: max by (instance) (cerebra_cerebellum_task_elapsed_seconds) > 600
        for: 1m
        labels: {severity: warning}
        annotations:
          summary: "A task has been running too long on {{ $labels.instance }}"
          description: "The current task has run for {{ $value | humanizeDuration }} without ending."
