# Alertmanager for the cerebra stack: every alert from deploy/prometheus/rules goes to the gateway, which keeps
# the firing set for `GET /alerts`, `cerebra status` and its web page (resolved alerts are sent too, to clear them).
# The webhook's own credential is the Bearer credential; start.sh writes it to the file below from
# $GATEWAY_ALERTS_TOKEN, the Docker secret gateway_alerts_token, or the random one the gateway generated in the
# shared volume alerts-credential (Alertmanager's config cannot read env).
route:
  receiver: gateway
  group_by: [alertname, instance, object, backend]
  group_wait: 5s
  group_interval: 1m
  repeat_interval: 1h

receivers:
  - name: gateway
    webhook_configs:
      - url: http://gateway:8080/alerts/webhook
        send_resolved: true
        http_config:
          authorization:
            type: Bearer
            credentials_file: /alertmanager/gateway_token
