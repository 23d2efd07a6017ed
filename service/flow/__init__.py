"""A strand request's flow, shared by the routers: `prepare` (upload → network input, in a
worker thread) → `offload.run_jobs` (the batching queue and the model) → `deliver` (network
output → fitted, refined strands → payload, in a worker thread).

Everything CPU-heavy runs in the runtime's stage pool (`offload.in_thread`, one thread per
core; a stage given up keeps its thread until it ends: service/pools.py) or in the model's
batching workers, never on the event loop. Each stage starts with a check of
the request's deadline (`admission.Ticket`, counted from arrival): a request past it is
cut there (504) instead of answering late.
"""
