"""benchmarks/run_server.py's reading of llama.cpp's per-request timings (the server's busy time and tokens)."""

from __future__ import annotations

import pytest
from benchmark_scripts import benchmark_module

LOG = """INFO:     127.0.0.1:5000 - "POST /v1/chat/completions HTTP/1.1" 200 OK
llama_perf_context_print:        load time =       5.67 ms
llama_perf_context_print: prompt eval time =     812.50 ms /    97 tokens (    8.38 ms per token,   119.38 tokens per second)
llama_perf_context_print:        eval time =    1200.00 ms /     8 runs   (  150.00 ms per token,     6.67 tokens per second)
llama_perf_context_print:       total time =    2100.25 ms /   105 tokens
llama_perf_context_print:    graphs reused =          7
llama_perf_context_print: prompt eval time =     100.00 ms /     3 tokens (   33.33 ms per token,    30.00 tokens per second)
llama_perf_context_print:        eval time =     900.00 ms /     7 runs   (  128.57 ms per token,     7.78 tokens per second)
llama_perf_context_print:       total time =    1050.00 ms /    10 tokens
"""


def test_server_work_sums_each_requests_timings():
    work = benchmark_module("run_server").server_work(LOG)
    assert work["seconds"] == pytest.approx(3.15025)
    assert (work["prompt_tokens"], work["generated"]) == (100, 15)
    assert work["prompt_seconds"] == pytest.approx(0.9125) and work["generate_seconds"] == pytest.approx(2.1)
    assert benchmark_module("run_server").server_work("no timings here")["seconds"] == 0.0
