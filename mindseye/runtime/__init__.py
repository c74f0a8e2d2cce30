"""How the stages run: the worker pool (:mod:`.executor`), progress bars (:mod:`.progress`), peak
memory (:mod:`.peak_memory`), the random streams (:mod:`.seeds`), workers that end with their parent
(:mod:`.parent_death`), the lock on a folder a stage writes (:mod:`.folder_lock`) and the switch of
the compiled parts (:mod:`.native`)."""
