// SPDX-License-Identifier: GPL-3.0-or-later
// The run panel's archive dialogs (docs/archive.md): login / registration,
// the run catalogue, and the audit log for administrators.
#pragma once

#include <QDialog>
#include <functional>

#include "geoyolo_slam/rviz/archive_link.h"

class QCheckBox;
class QComboBox;
class QLabel;
class QLineEdit;
class QTableWidget;

namespace geoyolo::rviz_panel {

/// Name and password (hidden); Log in, or Register (the first account of an
/// archive becomes its administrator). A refusal stays in the dialog.
class LoginDialog : public QDialog {
  Q_OBJECT
 public:
  LoginDialog(ArchiveLink& link, QWidget* parent = nullptr);
  /// For the tests: fill the fields and press a button.
  void fill(const QString& name, const QString& password);
  QString errorText() const;
 public Q_SLOTS:
  void logIn();
  void registerAccount();

 private:
  void attempt(bool create);
  ArchiveLink& link_;
  QLineEdit *name_ = nullptr, *password_ = nullptr;
  QLabel* error_ = nullptr;
};

/// The catalogue: every run with its status, start, mode, account, ATE and
/// outputs; administrators delete (into the trash).
class RunsDialog : public QDialog {
  Q_OBJECT
 public:
  RunsDialog(ArchiveLink& link, QWidget* parent = nullptr);
  int rows() const;
  QString errorText() const;
 public Q_SLOTS:
  void refresh();
  void deleteSelected();
  void emptyTrash();

 private:
  ArchiveLink& link_;
  QTableWidget* table_ = nullptr;
  QCheckBox* trash_ = nullptr;
  QLabel* error_ = nullptr;
};

/// The audit log, filtered by time, account and action; CSV export.
class AuditDialog : public QDialog {
  Q_OBJECT
 public:
  AuditDialog(ArchiveLink& link, QWidget* parent = nullptr);
  int rows() const;
  QString errorText() const;
  void setFilter(const QString& since, const QString& account, const QString& action);
  /// The shown lines as CSV to `path` (atomically); "" or the error.
  QString exportCsv(const QString& path);
 public Q_SLOTS:
  void refresh();
  void browseExport();

 private:
  archive::AuditFilter filter() const;
  ArchiveLink& link_;
  QLineEdit *since_ = nullptr, *account_ = nullptr, *action_ = nullptr;
  QTableWidget* table_ = nullptr;
  QLabel* error_ = nullptr;
  std::vector<archive::AuditEntry> shown_;
};

/// Administrators: the accounts; create one, disable or enable, reset its
/// password (which unlocks it), change its role. Refusals stay in the dialog.
class AccountsDialog : public QDialog {
  Q_OBJECT
 public:
  AccountsDialog(ArchiveLink& link, QWidget* parent = nullptr);
  int rows() const;
  QString errorText() const;
  /// For the tests: the fields, then a button.
  void fill(const QString& name, const QString& password, const QString& role);
 public Q_SLOTS:
  void refresh();
  void create();
  void toggleDisabled();
  void resetPassword();
  void changeRole();

 private:
  /// Runs `action` and shows its refusal, or refreshes the table.
  void attempt(const std::function<void()>& action);
  ArchiveLink& link_;
  QTableWidget* table_ = nullptr;
  QLineEdit *name_ = nullptr, *password_ = nullptr;
  QComboBox* role_ = nullptr;
  QLabel* error_ = nullptr;
};

}  // namespace geoyolo::rviz_panel
