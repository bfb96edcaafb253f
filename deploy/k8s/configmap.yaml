# Service settings (IONET_* environment variables); see docs/operations.md. The token secret
# (IONET_AUTH_SECRET) comes from the Secret `ionet-auth`, not from here.
apiVersion: v1
kind: ConfigMap
metadata:
  name: ionet-config
  namespace: ionet
data:
  IONET_HOST: "0.0.0.0"
  IONET_PORT: "8000"
  # A 2-CPU pod held the latency target for 80 streams on the project's machine, 100 while
  # it ran fast (docs/benchmarks.md). More are refused (overloaded, 1013) and reconnect to
  # another pod.
  IONET_MAX_SESSIONS: "80"
  # Checkpoints shared by every pod: a stream resumes on whichever pod it reconnects to.
  IONET_STATE_URL: redis://ionet-redis:6379/0
  IONET_CHECKPOINT_STRIDES: "30"
  IONET_IDLE_TIMEOUT_S: "60"
  IONET_MAX_SESSIONS_PER_CLIENT: "16"
  # preStop (10 s) + drain (at most this) fit in terminationGracePeriodSeconds (40 s).
  IONET_DRAIN_TIMEOUT_S: "20"
  # The origins of web pages allowed to open streams, comma-separated (e.g. your phone page).
  IONET_ALLOWED_ORIGINS: "https://ionet.example.com"
