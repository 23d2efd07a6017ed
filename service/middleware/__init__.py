"""The pure-ASGI middleware in front of every route (`stack.ServiceMiddleware`), one module
per concern, in the order a request meets them:

- `keys`: API keys (`HAIRNET_API_KEYS`): the API paths need `X-API-Key: KEY` or
  `Authorization: Bearer KEY`, else 401; probes, metrics, docs and the web page stay open;
- `drain`: after SIGTERM the API paths answer 503 `shutting_down` at once;
- `body_limits`: content types (a POST body of the wrong type gets 415 before it is read)
  and the body limit (`HAIRNET_MAX_BODY_BYTES`; `HAIRNET_MAX_JSON_BYTES` for a JSON body):
  a declared Content-Length above it gets 413 before anything is read; a chunked body is
  counted as it streams and answered 413 as soon as it passes the limit; every 413 carries
  `Connection: close`, so uvicorn closes the connection instead of reading the rest;
- admission (`stack`, service/admission.py): a POST that will use the CPU is admitted
  against the one bounded budget before its body is read, or answered 503 `overloaded` with
  a Retry-After from the measured service rate (and `Connection: close`); its `Ticket`
  (deadline from arrival) is `scope["state"]["ticket"]`, given back when the answer is out.
  Under uvicorn the edge admits as the head is parsed (`stack.edge_admission`,
  service/edge.py), so a burst is refused without starting the app; the middleware admits
  what the edge did not (TestClient, pipelined requests);
- metrics (`stack`): requests and latency by endpoint and status, requests in flight;
- `replies`: the middleware's own error answers, and `X-Model-Version` on every answer.
"""
