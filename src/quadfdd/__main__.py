from quadfdd.cli import run

run()
