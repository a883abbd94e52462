-- wrk's own percentiles, finer than `--latency`'s four: bench/api.py reads these lines.
-- (wrk keeps every request's latency, in microseconds, in one histogram.)
done = function(summary, latency, requests)
  for _, p in ipairs({50, 90, 99, 99.9}) do
    io.write(string.format("PERCENTILE %g %d\n", p, latency:percentile(p)))
  end
  io.write(string.format("PERCENTILE max %d\n", latency.max))
  io.write(string.format("TIMEOUTS %d\n", summary.errors.timeout))
end
