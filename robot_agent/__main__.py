"""`python -m robot_agent --id ID ...`: one robot agent."""

from robot_agent.agent import main

raise SystemExit(main())
