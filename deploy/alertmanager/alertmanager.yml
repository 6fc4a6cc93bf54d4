# Alertmanager for the cerebra stack: every alert from deploy/prometheus/rules goes to the gateway, which keeps
# the firing set for `GET /alerts`, `cerebra status` and its web page (resolved alerts are sent too, to clear them).
# The gateway's write token (when one is set) is the Bearer credential; start.sh writes it to the file below
# from $GATEWAY_TOKEN or the Docker secret /run/secrets/gateway_token (Alertmanager's config cannot read env).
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
