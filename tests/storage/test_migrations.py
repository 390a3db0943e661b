"""The Alembic migrations build exactly the schema the SQLAlchemy models declare: a model change
without its migration fails here, not on a user's database."""

from sqlalchemy import create_engine


def test_migrations_at_head_match_the_models(tmp_path):
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from storage.migrate import upgrade_to_head
    from storage.models import Base

    url = f"sqlite:///{tmp_path / 'schema.db'}"
    upgrade_to_head(url)
    with create_engine(url).connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
