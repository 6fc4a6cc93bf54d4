"""The tests' one Prometheus text reader: values by name and labels, and a missing series is an error."""

from __future__ import annotations

import pytest
from prometheus_client import CollectorRegistry, Counter, Gauge, generate_latest

from cerebra.testsupport.metrics import MissingSeriesError, has, samples, selector, value


def page() -> str:
    reg = CollectorRegistry()
    c = Counter("cerebra_test_decisions", "d", ["source"], registry=reg)
    c.labels("brain").inc(3)
    c.labels("fallback").inc(2)
    c.labels("safety_slowdown")   # exported at zero
    Gauge("cerebra_test_rtf", "r", registry=reg).set(0.5)
    return generate_latest(reg).decode()


def test_a_value_is_read_by_name_and_labels_and_summed_over_the_rest() -> None:
    text = page()
    assert value(text, "cerebra_test_decisions_total", source="brain") == 3.0
    assert value(text, "cerebra_test_decisions_total", source="safety_slowdown") == 0.0
    assert value(text, "cerebra_test_decisions_total") == 5.0
    assert value(text, "cerebra_test_rtf") == 0.5
    assert has(text, "cerebra_test_decisions_total", source="fallback")
    assert not has(text, "cerebra_test_decisions_total", source="nobody")
    assert {s.name for s in samples(text)} >= {"cerebra_test_decisions_total", "cerebra_test_decisions_created"}


@pytest.mark.parametrize("name, labels", [
    ("cerebra_test_decision_total", {}),                        # a renamed metric
    ("cerebra_test_decisions_total", {"source": "nobody"}),     # a label set never exported
    ("cerebra_test_decisions", {}),                             # the family name, not a sample name
])
def test_a_missing_series_is_an_error_not_zero(name: str, labels: dict[str, str]) -> None:
    with pytest.raises(MissingSeriesError, match="no series"):
        value(page(), name, **labels)


def test_the_error_names_what_the_page_has_under_that_name() -> None:
    with pytest.raises(MissingSeriesError, match=r"source.: .brain"):
        value(page(), "cerebra_test_decisions_total", source="nobody")


def test_a_series_as_the_page_writes_it() -> None:
    assert selector('cerebra_x_total{result="invalid",robot="r1"}') == ("cerebra_x_total",
                                                                         {"result": "invalid", "robot": "r1"})
    assert selector("cerebra_x_total") == ("cerebra_x_total", {})
    name, labels = selector('cerebra_test_decisions_total{source="fallback"}')
    assert value(page(), name, **labels) == 2.0
