# Logs to stderr only: no log files in the work tree.
version: 1
formatters:
  simple:
    format: "[%(asctime)s %(name)s] %(message)s"
handlers:
  console:
    class: logging.StreamHandler
    formatter: simple
    stream: ext://sys.stderr
root:
  level: INFO
  handlers: [console]
loggers:
  alembic: {level: WARNING}
  mlflow: {level: WARNING}
disable_existing_loggers: false
