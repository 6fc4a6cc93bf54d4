# Prometheus for the cerebra stack (docker compose service names as targets).
global:
  scrape_interval: 5s
  evaluation_interval: 5s
  external_labels:
    stack: cerebra

alerting:
  alertmanagers:
    - static_configs: [{targets: ["alertmanager:9093"]}]  # which routes them to the gateway (deploy/alertmanager)

rule_files:
  - rules/*.yml  # relative to this file (/etc/prometheus/rules in the container)

scrape_configs:
  - job_name: sim
    static_configs: [{targets: ["sim:9101"]}]
  - job_name: brain
    static_configs: [{targets: ["brain:8000"]}]
  - job_name: cerebellum
    static_configs: [{targets: ["cerebellum:9102"]}]
  - job_name: gateway
    static_configs: [{targets: ["gateway:8080"]}]
  - job_name: prometheus
    static_configs: [{targets: ["localhost:9090"]}]
