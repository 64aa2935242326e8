name: t
joints:
	- {name: a}
